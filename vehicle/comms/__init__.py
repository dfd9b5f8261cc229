"""Acoustic-modem message codecs (packets of at most 32 bytes).

``bitpack`` holds the MSB-first bit writer/reader and quantization helpers;
``state_packet`` the 20-byte team state packet.
"""

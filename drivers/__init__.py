"""Device protocols: sans-IO framers, decoders, encoders and commands.

The message vocabulary of the whole system lives in :mod:`drivers.records`.
"""

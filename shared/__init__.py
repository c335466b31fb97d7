"""mimic's common package: messages, codec, key expressions, bus helpers, settings."""

"""Scoring predictions: the official metrics per mode and their rule sets (`metrics`), the
per-scene terms a chunk is scored into (`scoring`), and accuracy by groups of scenes
(`breakdown`)."""

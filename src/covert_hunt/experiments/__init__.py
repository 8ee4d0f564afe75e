"""Experiments: the resumable, parallel reproduction of the paper's section IV."""

"""Adapters that turn human motion sources (GRAB/MyoDM, TACO, procedural) into Demonstrations."""

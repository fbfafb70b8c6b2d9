"""bidexhd: bimanual dexterous manipulation tasks and policies learned from human demonstrations."""

__version__ = "0.1.0"

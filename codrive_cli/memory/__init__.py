"""Multimodal few-shot memory: items of past situations in a Chroma store, retrieved by image + text similarity.

Importing this package is light; Chroma and the embedders' libraries load when a store or embedder is built.
"""

from codrive_cli.memory.items import KINDS, MemoryItem, Retrieved

__all__ = ["KINDS", "MemoryItem", "Retrieved"]

"""The arenas a walker performs in: the garage built from a layout, and a flat floor."""

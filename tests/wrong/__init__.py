"""The wrong-implementation corpus: typical mistakes each check must reject."""

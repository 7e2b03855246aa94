"""Model identification from FEA tables (LM fits, lookup tables): not implemented yet (issue 5)."""

__all__: list[str] = []

"""ppcdm: control software of the PP-PCDM offshore-crane payload positioning system."""

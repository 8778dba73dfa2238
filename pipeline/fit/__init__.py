"""The spreading law (Delta - Delta0_k)/2R = a We^n (see docs/fit.md)."""

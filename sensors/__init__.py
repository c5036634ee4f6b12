"""Pure sensor and link models (numpy in, numpy out, every random source seeded)."""

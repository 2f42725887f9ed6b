"""Rankers, one module per ranker (each exposes `RANKER`); the registry names them."""

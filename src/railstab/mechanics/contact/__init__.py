"""Wheel-rail contact: Kalker's creep coefficients, Hertz's ellipse."""

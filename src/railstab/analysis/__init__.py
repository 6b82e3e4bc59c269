"""Analyses of a model: modes at one speed, sweeps, critical speeds, variants, stiff limits, sensitivities."""

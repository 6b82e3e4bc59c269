"""Model files in, validated models out: reading, parameters, variants, overrides, validation."""

from .files import bundled_models, parse_override
from .model import Model, load_model, model_from_dict

__all__ = ["Model", "bundled_models", "load_model", "model_from_dict", "parse_override"]

"""Symbolic CasADi model of the cooperative dual-arm UVMS: the single source of truth.

Typical use::

    from modeling import load_params, build_model
    model = build_model(load_params("params/default.toml"))
    G = model.eval("constraint_jacobian", q_all)
"""

from .dynamics import ModelOptions
from .model import UVMSModel, build_model
from .params import ParameterError, UVMSParams, load_params

__all__ = ["ModelOptions", "ParameterError", "UVMSModel", "UVMSParams", "build_model",
           "load_params"]

"""Code generator: the model's CasADi Functions to dependency-free C (generated_c/)."""

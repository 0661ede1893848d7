"""Package data: the bundled upper-body URDF and its joint table (installed as ``humanpred.models``)."""

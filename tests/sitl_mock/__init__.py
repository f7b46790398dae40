"""The mock fleet's own tests, one module per module of ``sitl_mock`` where it makes sense."""

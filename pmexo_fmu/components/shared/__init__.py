"""What the FMUs share: the FMI slave base, its ports and exchange, the constants, the bounds, the integrator, the plant chain and the parameter machinery."""

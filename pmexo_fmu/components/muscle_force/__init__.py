"""The MuscleForce FMU: its physics (model.py), its FMU class (slave.py), its parameters, its page and reference CSV."""

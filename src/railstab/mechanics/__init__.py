"""The vehicle as mechanics: elements, kinematics, wheel-rail contact and creep, assembly."""

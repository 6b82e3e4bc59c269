"""From the matrices of the equations of motion to A(V), its eigenvalues and the stability rule."""

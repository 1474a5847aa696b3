"""The tolerances the kernel tests share, each with the error it allows for.

A test that compares float32 Warp kernels with a float64 reference, two kernel paths with each other, or a law
with its finite differences takes its tolerance from here rather than writing its own; a test against a closed form
or a published number keeps its tolerance beside the number (it says how close the physics is, not the arithmetic).
"""

KERNEL_VS_REFERENCE = 1e-4
"""float32 network kernels (edges, elbows, eq. 43) against the float64 reference of tests/reference.py: the largest
error relative to the largest value."""

SHEET_VS_LAW = 2e-4
"""float32 sheet kernels (membrane, plate) against their float64 laws, relative to the largest force: the sheet's
forces are sums over more elements per node than an edge's and lose a few more digits."""

TWO_PATHS = 1e-6
"""Two float32 evaluations of the same quantity in another order (fused against split kernels, a term left out
against its zero result), relative to the largest magnitude: a few units of float32 round-off."""

FD_REL, FD_ABS = 1e-5, 1e-6
"""A float64 law's forces against central differences of its energy: relative, and absolute as a fraction of the
largest force (the differences' truncation and cancellation)."""

CUDA_WORLDS = 1e-5
"""[m]: a batched world against its own run on CUDA after ~100 substeps, positions of networks of size ~1 m; the
atomic adds sum the forces in another order (on the CPU the comparison is bit for bit)."""

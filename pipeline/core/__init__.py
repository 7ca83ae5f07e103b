"""Pure numeric core: no file I/O, no globals, arrays in and arrays out.

Modules: :mod:`conditioning` (Butterworth filtering, stationary intervals, bias),
:mod:`roll` (roll models φ(u, ω)), :mod:`navigate` (the thesis's algorithms),
:mod:`geometry` (survey centreline and cross-track error), :mod:`metrics` (scores) and
:mod:`sweep` (vectorised λ sweeps).
"""

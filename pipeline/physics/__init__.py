"""Physics: closed forms and models, pure functions over numbers and arrays.

Radiometry (the lab's closed forms and Levoy's Ω), numerical integration on
the sphere, the solar position (NREL SPA via pvlib), the CIE general skies
and tilted surfaces, sky grids, the colours of the light and tone curves.
Nothing here reads a file or knows about settings or the command line;
functions take values with their units in their names and raise
``ValueError``/``TypeError``.
"""

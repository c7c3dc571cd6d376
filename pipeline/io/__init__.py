"""Input and output: files in (RAW, scene-linear and display images, EXIF, TIFF tags, panoramas,
response tables) and files out (atomic writes, result rows).

Errors here are :class:`~sunshade.errors.SunshadeError` s naming the file and
what to do.
"""

"""The caches of compiled programs (ground floor: imports nothing of urbannav).

* :mod:`urbannav.cache.xla`: JAX's persistent compilation cache for the command line;
* :mod:`urbannav.cache.programs`: compiled closed loops kept on disk by their structure.
"""

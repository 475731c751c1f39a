"""Native C FMUs of the catalog: build (``build``), Python-reference test vectors (``vectors``),
fmpy replay (``replay``), the C host (``host``) and the sanitizer driver (``sanitize``)."""

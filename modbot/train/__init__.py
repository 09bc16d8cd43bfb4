"""Training: the MBRL loop (Algorithm 1) as a headless, resumable product (``modbot train``)."""

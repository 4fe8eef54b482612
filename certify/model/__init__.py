"""The problem and the certificate as data (stage: model).

Takes a TOML problem file or Python values; gives a validated, symbolic ``Problem`` (expressions parsed
by an ``ast`` whitelist, never eval) and the ``Certificate`` record that the later stages fill in.
"""

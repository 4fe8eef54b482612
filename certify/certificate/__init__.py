"""The certificate file and its re-check from the file alone (stage: certificate).

Takes a certificate file (JSON, ``schema/certificate.schema.json``); gives a ``CheckReport`` that re-proves
every stored claim without re-solving (``check.check_certificate``; ``io.load_certificate``).
The ``Certificate`` type itself is data of the model (``certify.model.certificate``).
"""

"""The HTTP edge: reading bodies under limits (``body``), framing and timeouts (``middleware``,
``protocol``), API keys (``security``), errors as problem+json (``errors``), the OpenAPI
document (``openapi``)."""

"""gyrodrift HTTP service: a thin FastAPI layer over ``core`` with the ``api_schemas`` contract.

``app.main`` holds the factory (``create_app``) and the ASGI app; ``python -m app`` serves it.
"""

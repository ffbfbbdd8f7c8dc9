"""The HTTP face of teachd: ``create_app`` (FastAPI), routers per resource, problem+json errors."""

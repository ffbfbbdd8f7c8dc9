"""Request and response bodies, one module per entity (Create / Public / List, as the FastAPI template)."""

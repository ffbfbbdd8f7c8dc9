"""One router per resource. Routers are thin: validate, authorise, call the store, answer."""

"""The HTTP layer: the FastAPI app, its routes, middleware, workers and pages.

The only package that imports FastAPI, Starlette or uvicorn; nothing below it imports it.
"""

"""The one error type for bad layouts, so callers can catch it and users read what is wrong."""


class LayoutError(ValueError):
    """A layout, layout file or map that cannot be used; the message names the field, cell or line."""

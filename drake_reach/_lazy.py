"""Systems defined on first use, so that importing a module's values and math
(``QuadrotorParameters``, ``lag_error_bound``, ...) loads no systems framework."""


def lazy_attributes(module_name: str, factory, names):
    """A module ``__getattr__`` (PEP 562) serving ``names`` from ``factory()``.

    Args:
        module_name: the module's ``__name__``, for the AttributeError.
        factory: called once, on first access; returns a dict name -> object.
        names: the names it serves.
    """
    names = frozenset(names)
    cache = {}

    def __getattr__(name):
        if name in names:
            if not cache:
                cache.update(factory())
            return cache[name]
        raise AttributeError(f"module {module_name!r} has no attribute {name!r}")

    return __getattr__

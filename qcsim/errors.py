"""One exception type for every bad input, so the command line can turn it into one line and exit 2."""


class QcsimInputError(ValueError):
    """A parameter, file or option has a value qcsim cannot use.

    The message always names the parameter, the value given, and what is allowed.
    """

    def __init__(self, name: str, value: object, allowed: str):
        self.name, self.value, self.allowed = name, value, allowed
        super().__init__(f"{name}={value!r} is invalid: {allowed}")

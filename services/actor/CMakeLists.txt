# The actor service (issue 4).

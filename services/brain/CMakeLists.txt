# The brain service (issue 5).

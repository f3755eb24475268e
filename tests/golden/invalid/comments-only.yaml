# case: read: only comments
# nothing here
# still nothing

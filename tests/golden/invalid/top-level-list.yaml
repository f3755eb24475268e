# case: schema: a list instead of a mapping
- version: 1
- name: x

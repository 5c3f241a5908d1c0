# @package _global_
methods: [ccil]

# @package _global_
methods: [bc]

# @package _global_
methods: [bc, noisebc, ccil]

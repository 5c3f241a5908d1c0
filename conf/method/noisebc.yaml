# @package _global_
methods: [noisebc]

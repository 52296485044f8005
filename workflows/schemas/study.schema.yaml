$schema: "https://json-schema.org/draft/2020-12/schema"
title: otmfrac study
description: >
  A parameter study: one scene, fixed overrides, and swept scene keys (full factorial).
  Read by the Snakefile through snakemake's `validate`; docs/workflow.md explains every key.
type: object
additionalProperties: false
required: [name, scene, sweep]
properties:
  name:
    description: results go to <results_dir>/<name>/
    type: string
    pattern: "^[A-Za-z0-9][A-Za-z0-9_.-]*$"
  description:
    type: string
  scene:
    description: scene YAML, relative to the working directory (the repository root) or absolute
    type: string
    minLength: 1
  set:
    description: fixed overrides for every run, dotted scene key -> value (any YAML value)
    type: object
    default: {}
    propertyNames:
      pattern: "^[A-Za-z_][A-Za-z0-9_]*(\\.[A-Za-z_][A-Za-z0-9_]*)*$"
  sweep:
    description: >
      swept parameters, each a dotted scene key or the name of a derived parameter, mapped to a
      non-empty list of distinct scalar values; the runs are the full factorial
    type: object
    minProperties: 1
    propertyNames:
      pattern: "^[A-Za-z_][A-Za-z0-9_]*(\\.[A-Za-z_][A-Za-z0-9_]*)*$"
    additionalProperties:
      type: array
      minItems: 1
      uniqueItems: true
      items:
        type: [number, string, boolean]
  derived:
    description: named parameters that set a scene key through a template
    type: object
    default: {}
    propertyNames:
      pattern: "^[A-Za-z_][A-Za-z0-9_]*$"
    additionalProperties:
      type: object
      additionalProperties: false
      required: [key]
      properties:
        key:
          description: the dotted scene key this parameter sets
          type: string
          pattern: "^[A-Za-z_][A-Za-z0-9_]*(\\.[A-Za-z_][A-Za-z0-9_]*)*$"
        template:
          description: >
            the value given to the key; every string in it has "{value}" replaced by the swept
            value and is then read as YAML (so "-{value}" becomes a number)
          default: "{value}"
        units:
          description: units of the swept value (recorded in sweep.nc)
          type: string
  threads:
    description: threads per run
    type: integer
    minimum: 1
    default: 1
  results_dir:
    description: parent directory of the study's results
    type: string
    minLength: 1
    default: results
  banthia:
    description: >
      compute the Banthia table and figure (needs a hammer and supports, i.e. a three-point-bend scene)
    type: boolean
    default: true

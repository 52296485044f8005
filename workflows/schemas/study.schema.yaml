$schema: "https://json-schema.org/draft/2020-12/schema"
title: otmfrac study
description: >
  A parameter study: one scene, fixed overrides, and swept scene keys (full factorial); or
  several cases, each its own scene with its own overrides and sweep (the convergence study).
  Read by the Snakefile through snakemake's `validate`; docs/workflow.md explains every key.
  That a study has either scene + sweep or cases is checked by studylib.check_study.
type: object
additionalProperties: false
required: [name]
properties:
  name:
    description: results go to <results_dir>/<name>/
    type: string
    pattern: "^[A-Za-z0-9][A-Za-z0-9_.-]*$"
  description:
    type: string
  scene:
    $ref: "#/$defs/scene"
  set:
    $ref: "#/$defs/set"
    default: {}
  sweep:
    $ref: "#/$defs/sweep"
  derived:
    $ref: "#/$defs/derived"
    default: {}
  cases:
    description: >
      named cases, each a scene with its own set, sweep and derived parameters (and optionally a
      convergence block); runs go to runs/<case>/<parameters>/
    type: object
    minProperties: 1
    propertyNames:
      pattern: "^[A-Za-z][A-Za-z0-9_-]*$"
    additionalProperties:
      type: object
      additionalProperties: false
      required: [scene, sweep]
      properties:
        description:
          type: string
        scene:
          $ref: "#/$defs/scene"
        set:
          $ref: "#/$defs/set"
          default: {}
        sweep:
          $ref: "#/$defs/sweep"
        derived:
          $ref: "#/$defs/derived"
          default: {}
        banthia:
          description: Banthia table of the case (not made for cases; reserved, must be false)
          const: false
        convergence:
          description: what the convergence analysis (otmfrac.analysis.convergence) measures in this case
          type: object
          additionalProperties: false
          required: [quantities, reference]
          properties:
            parameter:
              description: the swept key the errors are tabulated against (default the only swept key)
              type: string
            order:
              description: >
                fit an observed order in the parameter and allow Richardson extrapolation
                (default true when the parameter is a nodal spacing, a key ending in .mesh.h)
              type: boolean
            quantities:
              description: names from otmfrac.analysis.convergence.QUANTITIES
              type: array
              minItems: 1
              uniqueItems: true
              items:
                type: string
            reference:
              description: analytic (from the scene), richardson (three finest levels) or finest
              enum: [analytic, richardson, finest]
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
$defs:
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

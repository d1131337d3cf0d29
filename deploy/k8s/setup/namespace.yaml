# Everything nudge runs lives in one namespace.
apiVersion: v1
kind: Namespace
metadata:
  name: nudge
  labels:
    app.kubernetes.io/part-of: nudge

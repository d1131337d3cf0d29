# The evaluator: the paper's attack protocol on request
# (`nudge eval remote --server https://nudge-evaluator:50053 ...`).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: nudge-evaluator
  namespace: nudge
  labels: &labels
    app.kubernetes.io/name: nudge-evaluator
    app.kubernetes.io/component: evaluator
    app.kubernetes.io/part-of: nudge
spec:
  replicas: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: nudge-evaluator
  template:
    metadata:
      labels: *labels
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 65532
        runAsGroup: 65532
        seccompProfile:
          type: RuntimeDefault
      terminationGracePeriodSeconds: 30
      containers:
        - name: evaluator
          image: nudge:0.1.0
          imagePullPolicy: IfNotPresent
          args:
            - evaluator
            - --listen=0.0.0.0:50053
            - --runs=/runs
            - --metrics-listen=0.0.0.0:9090
            - --tls-cert=/tls/tls.crt
            - --tls-key=/tls/tls.key
            - --token-file=/token/token
          ports:
            - name: grpc
              containerPort: 50053
            - name: metrics
              containerPort: 9090
          startupProbe:
            exec:
              command: ["/nudge", "health", "--server", "https://127.0.0.1:50053", "--tls-ca", "/ca/ca.pem"]
            periodSeconds: 2
            failureThreshold: 60
          readinessProbe:
            httpGet:
              path: /readyz
              port: metrics
            periodSeconds: 5
          livenessProbe:
            exec:
              command: ["/nudge", "health", "--server", "https://127.0.0.1:50053", "--tls-ca", "/ca/ca.pem"]
            periodSeconds: 10
            timeoutSeconds: 5
            failureThreshold: 3
          resources:
            requests:
              cpu: "1"
              memory: 256Mi
            limits:
              cpu: "2"
              memory: 1Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: tls
              mountPath: /tls
              readOnly: true
            - name: token
              mountPath: /token
              readOnly: true
            - name: ca
              mountPath: /ca
              readOnly: true
            - name: runs
              mountPath: /runs
              readOnly: true
      volumes:
        - name: tls
          secret:
            secretName: nudge-evaluator-tls
        - name: token
          secret:
            secretName: nudge-token
        - name: ca
          configMap:
            name: nudge-ca
        # The learner's volume is ReadWriteOnce: the evaluator gets its
        # own (empty here). Requests may always carry checkpoint bytes
        # (`nudge eval remote --nominal FILE`); mount a copy of the runs
        # (or a ReadWriteMany claim) here to name them by run.
        - name: runs
          emptyDir: {}
---
apiVersion: v1
kind: Service
metadata:
  name: nudge-evaluator
  namespace: nudge
  labels:
    app.kubernetes.io/name: nudge-evaluator
    app.kubernetes.io/part-of: nudge
spec:
  type: ClusterIP
  selector:
    app.kubernetes.io/name: nudge-evaluator
  ports:
    - name: grpc
      port: 50053
      targetPort: grpc
    - name: metrics
      port: 9090
      targetPort: metrics
